// The web client in headless Chromium against the gateway over in-process fakes: a command
// in the page's URL only fills the form (a link never moves the arm); pressing Run (a script
// on the page's own origin clicks it) runs it, follows the job's events and shows the result.
// The screenshot is kept in build/artifacts/web_client.png.
// The cell file's Eigen types first (httplib's resolv.h, pulled in by other headers, defines `_res`).
#include "services/common/cell_config.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <thread>

#include "gateway/fake_services.h"
#include "gateway/http_api.h"
#include "gateway/job_store.h"
#include "gateway/orchestrator.h"
#include "services/common/config.h"

namespace behact::gateway {
namespace {

std::string FindChromium() {
  for (const char* p : {"/usr/bin/chromium", "/usr/bin/chromium-browser", "/usr/bin/google-chrome"}) {
    if (access(p, X_OK) == 0) return p;
  }
  return "";
}

/// Copies the shipped page into `web_dir` and adds `name`: index.html with `script` before
/// </body> (a user's clicks; --dump-dom cannot click). False when the page has no </body>.
bool WritePageWithScript(const std::string& web_dir, const std::string& name, const std::string& script) {
  const std::string shipped = ResolveProjectPath("gateway/web");
  std::filesystem::remove_all(web_dir);
  std::filesystem::copy(shipped, web_dir, std::filesystem::copy_options::recursive);
  std::stringstream index;
  index << std::ifstream(shipped + "/index.html").rdbuf();
  std::string page = index.str();
  const size_t body_end = page.rfind("</body>");
  if (body_end == std::string::npos) return false;
  page.insert(body_end, script);
  std::ofstream(web_dir + "/" + name) << page;
  return true;
}

/// Headless Chromium's flags for these tests, with the page's virtual time budget.
std::string ChromiumFlags(int virtual_time_ms) {
  return " --headless --no-sandbox --disable-gpu --disable-quic --no-first-run --disable-background-networking"
         " --disable-component-update --disable-sync --disable-dev-shm-usage --virtual-time-budget=" +
         std::to_string(virtual_time_ms);
}

std::string RunCommand(const std::string& cmd) {
  std::string out;
  std::unique_ptr<FILE, int (*)(FILE*)> pipe(popen(cmd.c_str(), "r"), pclose);
  if (!pipe) return out;
  std::array<char, 4096> buf;
  size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), pipe.get())) > 0) out.append(buf.data(), n);
  return out;
}

TEST(WebClient, RunsACommandAndShowsEachStepInHeadlessChromium) {
  const std::string chromium = FindChromium();
  if (chromium.empty()) {
    GTEST_SKIP() << "chromium is not installed (apt-get install chromium); skipping the browser test";
  }
  testing::FakeStack fakes;
  std::string dir = ::testing::TempDir() + "/behact_web_test_" + std::to_string(getpid());
  std::filesystem::create_directories(dir);
  auto store = OpenJobStore(dir + "/jobs.db");
  ASSERT_TRUE(store.ok());
  Metrics metrics;
  OrchestratorOptions opts;
  opts.endpoints = {fakes.brain_server.address(), fakes.actor_server.address(), fakes.bridge_server.address(),
                    fakes.sim_server.address()};
  opts.action_source = ActionSource::kExpert;
  Orchestrator orch(opts, store->get(), &metrics);
  ASSERT_TRUE(orch.Start().ok());
  // The shipped page, plus click.html: the same page with a script that presses Run once loaded.
  const std::string shipped = ResolveProjectPath("gateway/web");
  ASSERT_TRUE(std::filesystem::exists(shipped + "/index.html")) << shipped;
  HttpOptions http;
  http.web_dir = dir + "/web";
  ASSERT_TRUE(WritePageWithScript(http.web_dir, "click.html",
                                  "  <script>document.getElementById('run-btn').click();</script>\n"));
  HttpApi api(&orch, &metrics, http);
  auto port = api.Bind("127.0.0.1", 0);
  ASSERT_TRUE(port.ok());
  std::thread serve([&] { api.Serve(); });

  const std::string base = "'http://127.0.0.1:" + std::to_string(*port);
  const std::string flags = ChromiumFlags(15000);
  // A crafted link, run=1 included, only fills the form: no plan, no job.
  std::string dom =
      RunCommand("timeout 90 " + chromium + flags + " --user-data-dir=" + dir + "/profile-link --dump-dom " + base +
                 "/?command=put%20the%20poker%20in%20the%20box&run=1'" + " 2>/dev/null");
  EXPECT_NE(dom.find("Press Run to run this command."), std::string::npos) << dom;
  EXPECT_EQ(fakes.brain.plans.load(), 0) << "the link must not plan or run anything";
  auto listed = orch.List(10);
  ASSERT_TRUE(listed.ok());
  EXPECT_TRUE(listed->empty()) << "the link must not create a job";

  const std::string url = base + "/click.html?command=put%20the%20poker%20in%20the%20box'";
  std::string profile = dir + "/profile-dom";
  dom = RunCommand("timeout 90 " + chromium + flags + " --user-data-dir=" + profile + " --dump-dom " + url +
                   " 2>/dev/null");
  EXPECT_NE(dom.find("succeeded: put the poker in the box"), std::string::npos) << dom;
  EXPECT_NE(dom.find("drop box"), std::string::npos);
  EXPECT_NE(dom.find("voxel 50,0,0"), std::string::npos) << "each step's action is shown";
  EXPECT_NE(dom.find("class=\"cell-idle\">default \u2014 idle</li>"), std::string::npos) << "the cells are listed";
  EXPECT_NE(dom.find("<option value=\"default\">cell default</option>"), std::string::npos) << "a cell can be chosen";

  // A command the brain refuses shows its "did you mean" candidates as buttons to pick.
  const std::string refused = base + "/click.html?command=cover%20the%20poker'";
  dom = RunCommand("timeout 90 " + chromium + flags + " --user-data-dir=" + dir + "/profile-refused --dump-dom " +
                   refused + " 2>/dev/null");
  EXPECT_NE(dom.find("infeasible: the library has no behavior to cover an object"), std::string::npos) << dom;
  EXPECT_NE(dom.find("Did you mean: "), std::string::npos) << dom;
  EXPECT_NE(dom.find(">uncover the poker</button>"), std::string::npos) << dom;

  const std::string root = ResolveProjectPath(".");
  std::filesystem::create_directories(root + "/build/artifacts");
  const std::string shot = root + "/build/artifacts/web_client.png";
  std::filesystem::remove(shot);
  RunCommand("timeout 90 " + chromium + flags + " --user-data-dir=" + dir + "/profile-shot --window-size=1280,900" +
             " --screenshot=" + shot + " " + url + " 2>/dev/null");
  ASSERT_TRUE(std::filesystem::exists(shot)) << "no screenshot at " << shot;
  EXPECT_GT(std::filesystem::file_size(shot), 1000u);

  orch.Stop(std::chrono::milliseconds(1000));
  api.Stop();
  serve.join();
}


// A supervised job through the page: the operator panel shows each pending step's observation;
// the script accepts step 1, clicks the image's centre for step 2 (a pixel substitute) and
// accepts step 3, and the job ends succeeded with the clicked pixel's voxel executed.
TEST(WebClient, SupervisesAJobAcceptingAndClickingOnTheObservation) {
  const std::string chromium = FindChromium();
  if (chromium.empty()) {
    GTEST_SKIP() << "chromium is not installed (apt-get install chromium); skipping the browser test";
  }
  testing::FakeStack fakes;
  std::string dir = ::testing::TempDir() + "/behact_web_supervised_" + std::to_string(getpid());
  std::filesystem::create_directories(dir);
  auto store = OpenJobStore(dir + "/jobs.db");
  ASSERT_TRUE(store.ok());
  Metrics metrics;
  OrchestratorOptions opts;
  opts.endpoints = {fakes.brain_server.address(), fakes.actor_server.address(), fakes.bridge_server.address(),
                    fakes.sim_server.address()};
  opts.action_source = ActionSource::kActor;
  CellConfig cell;  // a box the fake camera (base origin, looking along +z, depth 0.5 m) sees
  cell.bounds.min_m = Eigen::Vector3d(-0.4, -0.3, 0.3);
  cell.bounds.max_m = Eigen::Vector3d(0.4, 0.3, 0.7);
  cell.grid_dims = Eigen::Vector3i::Constant(40);
  opts.cell_config = std::make_shared<const CellConfig>(cell);
  Orchestrator orch(opts, store->get(), &metrics);
  ASSERT_TRUE(orch.Start().ok());
  HttpOptions http;
  http.web_dir = dir + "/web";
  // The operator's clicks, as a user makes them once each step's image is shown.
  ASSERT_TRUE(WritePageWithScript(http.web_dir, "supervise.html", R"(  <script>
    document.getElementById('supervised').checked = true;
    document.getElementById('run-btn').click();
    let done = 0;
    const tick = () => {
      const op = document.getElementById('operator');
      const step = op.hidden ? 0 : parseInt(op.dataset.step || '0', 10);
      if (step === done + 1) {
        done = step;
        if (step === 2) {
          const img = document.getElementById('op-image');
          const r = img.getBoundingClientRect();
          img.dispatchEvent(new MouseEvent('click', {bubbles: true, clientX: r.left + r.width * 4.5 / 8,
                                                     clientY: r.top + r.height * 3.5 / 6}));
        } else {
          document.getElementById('op-accept').click();
        }
      }
      if (done < 3) setTimeout(tick, 50);
    };
    tick();
  </script>
)"));
  HttpApi api(&orch, &metrics, http);
  auto port = api.Bind("127.0.0.1", 0);
  ASSERT_TRUE(port.ok());
  std::thread serve([&] { api.Serve(); });

  const std::string url =
      "'http://127.0.0.1:" + std::to_string(*port) + "/supervise.html?command=put%20the%20poker%20in%20the%20box'";
  const std::string flags = ChromiumFlags(20000);
  const std::string dom = RunCommand("timeout 90 " + chromium + flags + " --user-data-dir=" + dir +
                                     "/profile --dump-dom " + url + " 2>/dev/null");
  EXPECT_NE(dom.find("succeeded: put the poker in the box"), std::string::npos) << dom;
  EXPECT_NE(dom.find("[operator]"), std::string::npos) << "the substituted step shows its source";
  {
    std::lock_guard<std::mutex> l(fakes.bridge.mu);
    ASSERT_EQ(fakes.bridge.executed.size(), 3u);
    const Eigen::Vector3i centre = *cell.grid().PointToIndex(Eigen::Vector3d(0, 0, 0.5));  // pixel (4, 3)
    const auto& v = fakes.bridge.executed[1].action().voxel();
    EXPECT_EQ(Eigen::Vector3i(v.x(), v.y(), v.z()), centre);
    EXPECT_EQ(fakes.bridge.executed[0].action().voxel().x(), 10) << "step 1 ran as proposed";
  }
  auto jobs = orch.List(1);
  ASSERT_TRUE(jobs.ok());
  ASSERT_EQ(jobs->size(), 1u);
  EXPECT_TRUE(jobs->front().supervised);
  EXPECT_EQ(jobs->front().corrected_steps, 1);

  orch.Stop(std::chrono::milliseconds(1000));
  api.Stop();
  serve.join();
}

}  // namespace
}  // namespace behact::gateway
