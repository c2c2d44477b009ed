// Every refusal of the request policy with its status, code and message, and the requests it
// lets through (same origin, listed origins and their preflight, the right token).
#include "gateway/request_policy.h"

#include <gtest/gtest.h>

namespace behact::gateway {
namespace {

using Kind = PolicyDecision::Kind;

RequestHead Head(std::string method, std::string path, std::string host = "127.0.0.1:8080") {
  RequestHead h;
  h.method = std::move(method);
  h.path = std::move(path);
  h.host = std::move(host);
  return h;
}

RequestHead JsonPost(std::string path, std::string host = "127.0.0.1:8080") {
  RequestHead h = Head("POST", std::move(path), std::move(host));
  h.content_type = "application/json";
  h.content_length = "20";
  return h;
}

std::string Header(const PolicyDecision& d, const std::string& name) {
  for (const auto& [n, v] : d.headers) {
    if (n == name) return v;
  }
  return "";
}

RequestPolicy Policy(RequestPolicyOptions o = {}) {
  o.port = 8080;
  return RequestPolicy(std::move(o));
}

TEST(RequestPolicy, LoopbackNamesAreServedByDefaultAndForeignHostsAre421) {
  const RequestPolicy p = Policy();
  for (const char* host : {"127.0.0.1:8080", "localhost:8080", "LOCALHOST:9999", "[::1]:8080", "localhost"}) {
    EXPECT_EQ(p.Check(Head("GET", "/v1/commands", host)).kind, Kind::kPass) << host;
  }
  const PolicyDecision d = p.Check(Head("GET", "/v1/commands", "evil.example.com:8080"));
  EXPECT_EQ(d.kind, Kind::kRefuse);
  EXPECT_EQ(d.http_status, 421);
  EXPECT_EQ(d.code, "misdirected_request");
  EXPECT_EQ(d.message,
            "Host 'evil.example.com:8080' is not served here: the gateway answers to localhost, 127.0.0.1, [::1] "
            "(add names with --allowed-host)");
  // "localhost.evil.com" is not "localhost"; a missing Host is refused too.
  EXPECT_EQ(p.Check(Head("GET", "/", "localhost.evil.com:8080")).http_status, 421);
  RequestHead none = Head("GET", "/");
  none.host.reset();
  const PolicyDecision missing = p.Check(none);
  EXPECT_EQ(missing.http_status, 421);
  EXPECT_EQ(missing.message.rfind("no Host header: ", 0), 0u) << missing.message;
}

TEST(RequestPolicy, ProbesAnswerAnyHostButNothingElseDoes) {
  const RequestPolicy p = Policy();
  for (const char* path : {"/healthz", "/readyz", "/metrics"}) {
    EXPECT_EQ(p.Check(Head("GET", path, "10.1.2.3:8080")).kind, Kind::kPass) << path;
  }
  EXPECT_EQ(p.Check(Head("POST", "/healthz", "10.1.2.3:8080")).http_status, 421);
  // A rebinding page reading a probe sends its own name as Host and Origin: that is not "own".
  RequestHead rebound = Head("GET", "/metrics", "evil.example.com:8080");
  rebound.origin = "http://evil.example.com:8080";
  EXPECT_EQ(p.Check(rebound).http_status, 403);
  EXPECT_EQ(p.Check(Head("GET", "/index.html", "10.1.2.3:8080")).http_status, 421);
}

TEST(RequestPolicy, AllowedHostsReplaceTheDefaultAndMayPinAPort) {
  const RequestPolicy p = Policy({.allowed_hosts = {"robot.local", "proxy.example.com:443"}});
  EXPECT_EQ(p.Check(Head("GET", "/", "robot.local:8080")).kind, Kind::kPass);
  EXPECT_EQ(p.Check(Head("GET", "/", "Robot.Local")).kind, Kind::kPass);
  EXPECT_EQ(p.Check(Head("GET", "/", "proxy.example.com:443")).kind, Kind::kPass);
  EXPECT_EQ(p.Check(Head("GET", "/", "proxy.example.com:8443")).http_status, 421);
  EXPECT_EQ(p.Check(Head("GET", "/", "localhost:8080")).http_status, 421);
}

TEST(RequestPolicy, CrossOriginRequestsAre403UnlessListed) {
  const RequestPolicy p = Policy();
  RequestHead same = JsonPost("/v1/commands");
  same.origin = "http://127.0.0.1:8080";
  EXPECT_EQ(p.Check(same).kind, Kind::kPass);
  EXPECT_TRUE(p.Check(same).headers.empty()) << "same origin needs no CORS headers";

  RequestHead foreign = JsonPost("/v1/commands");
  foreign.origin = "https://evil.example.com";
  const PolicyDecision d = p.Check(foreign);
  EXPECT_EQ(d.kind, Kind::kRefuse);
  EXPECT_EQ(d.http_status, 403);
  EXPECT_EQ(d.code, "cross_origin_refused");
  EXPECT_EQ(d.message,
            "Origin 'https://evil.example.com' may not call this gateway: only its own origin and the --cors-origin "
            "list may");
  // Another loopback name is another origin; so are another port, another scheme and "null".
  for (const char* o : {"http://localhost:8080", "http://127.0.0.1:9090", "https://127.0.0.1:8080", "null"}) {
    RequestHead h = Head("GET", "/v1/commands");
    h.origin = o;
    EXPECT_EQ(p.Check(h).http_status, 403) << o;
  }
}

TEST(RequestPolicy, ListedOriginsGetCorsHeadersAndTheirPreflight) {
  const RequestPolicy p = Policy({.token = "t0k", .cors_origins = {"https://ui.example.com/"}});
  RequestHead pre = Head("OPTIONS", "/v1/commands");
  pre.origin = "https://ui.example.com";
  const PolicyDecision d = p.Check(pre);
  EXPECT_EQ(d.kind, Kind::kPreflight) << "a preflight carries no token";
  EXPECT_EQ(d.http_status, 204);
  EXPECT_EQ(Header(d, "Access-Control-Allow-Origin"), "https://ui.example.com");
  EXPECT_EQ(Header(d, "Access-Control-Allow-Headers"), "Authorization, Content-Type");

  RequestHead get = Head("GET", "/v1/commands");
  get.origin = "https://ui.example.com";
  get.authorization = "Bearer t0k";
  const PolicyDecision ok = p.Check(get);
  EXPECT_EQ(ok.kind, Kind::kPass);
  EXPECT_EQ(Header(ok, "Access-Control-Allow-Origin"), "https://ui.example.com");
  EXPECT_EQ(Header(ok, "Vary"), "Origin");
  get.origin = "https://other.example.com";
  EXPECT_EQ(p.Check(get).http_status, 403);

  const RequestPolicy any = Policy({.cors_origins = {"*"}});
  EXPECT_EQ(Header(any.Check(get), "Access-Control-Allow-Origin"), "*");
}

TEST(RequestPolicy, TokenIsRequiredOnV1Only) {
  const RequestPolicy p = Policy({.token = "s3cret"});
  RequestHead h = Head("GET", "/v1/commands");
  PolicyDecision d = p.Check(h);
  EXPECT_EQ(d.http_status, 401);
  EXPECT_EQ(d.code, "unauthenticated");
  EXPECT_EQ(d.message, "missing 'Authorization: Bearer <token>' header");
  EXPECT_EQ(Header(d, "WWW-Authenticate"), "Bearer");
  h.authorization = "Bearer wrong";
  d = p.Check(h);
  EXPECT_EQ(d.http_status, 401);
  EXPECT_EQ(d.message, "wrong bearer token");
  h.authorization = "Basic czNjcmV0";
  EXPECT_EQ(p.Check(h).message, "the Authorization header is not 'Bearer <token>'");
  h.authorization = "Bearer s3cre";
  EXPECT_EQ(p.Check(h).http_status, 401) << "a prefix of the token is wrong";
  h.authorization = "bearer s3cret";
  EXPECT_EQ(p.Check(h).kind, Kind::kPass);
  EXPECT_EQ(p.Check(Head("GET", "/v1")).http_status, 401);
  for (const char* open : {"/healthz", "/readyz", "/metrics", "/", "/app.js"}) {
    EXPECT_EQ(p.Check(Head("GET", open)).kind, Kind::kPass) << open;
  }
}

TEST(RequestPolicy, ABodyMustBeJson) {
  const RequestPolicy p = Policy();
  RequestHead h = JsonPost("/v1/commands");
  EXPECT_EQ(p.Check(h).kind, Kind::kPass);
  h.content_type = "Application/JSON; charset=utf-8";
  EXPECT_EQ(p.Check(h).kind, Kind::kPass);
  h.content_type = "text/plain";
  PolicyDecision d = p.Check(h);
  EXPECT_EQ(d.http_status, 415);
  EXPECT_EQ(d.code, "unsupported_media_type");
  EXPECT_EQ(d.message, "a request body must be sent as 'Content-Type: application/json' (got 'text/plain')");
  h.content_type.reset();
  EXPECT_EQ(p.Check(h).message, "a request body must be sent as 'Content-Type: application/json' (got none)");
  h.content_type = "application/x-www-form-urlencoded";
  EXPECT_EQ(p.Check(h).http_status, 415);
  h.content_type = "application/jsonp";
  EXPECT_EQ(p.Check(h).http_status, 415);
  // A chunked body counts as a body; an empty POST (cancel) needs no type.
  RequestHead chunked = Head("POST", "/v1/commands");
  chunked.transfer_encoding = "chunked";
  EXPECT_EQ(p.Check(chunked).http_status, 415);
  RequestHead cancel = Head("POST", "/v1/commands/cmd_1/cancel");
  EXPECT_EQ(p.Check(cancel).kind, Kind::kPass);
  cancel.content_length = "0";
  EXPECT_EQ(p.Check(cancel).kind, Kind::kPass);
}

TEST(RequestPolicy, TheBrowserAttackIsRefusedBeforeTheTokenIsRead) {
  // A page on evil.example.com posting text/plain (a "simple" request, no preflight).
  const RequestPolicy p = Policy();
  RequestHead h = Head("POST", "/v1/commands");
  h.origin = "https://evil.example.com";
  h.content_type = "text/plain";
  h.content_length = "40";
  EXPECT_EQ(p.Check(h).http_status, 403);
  // The same through DNS rebinding: the page's origin is its own name, so is Host.
  h.host = "evil.example.com:8080";
  h.origin = "http://evil.example.com:8080";
  EXPECT_EQ(p.Check(h).http_status, 421);
}

}  // namespace
}  // namespace behact::gateway
