// Fuzzes the knowledge-base loader, KnowledgeBase::LoadFile (services/brain/knowledge_base.h),
// on the bytes of a configs/knowledge_base.json file. A KB that loads is then used as the brain
// uses it: every document validated and the embedded planner built from it and asked a
// command, so that its examples, objects and lexicon are exercised too.

#include <cstdint>

#include "fuzz/fuzz_util.h"
#include "services/brain/embedded_planner.h"
#include "services/brain/knowledge_base.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = behact::fuzz::WriteScratchFile("knowledge_base.json", data, size);
  auto kb = behact::brain::KnowledgeBase::LoadFile(path);
  if (!kb.ok()) return 0;
  for (const behact::brain::Document& d : kb->documents()) (void)kb->Validate(d);
  const behact::brain::EmbeddedPlanner planner(*kb);
  behact::brain::PlanInput input;
  input.command = "put the poker in the box and then uncover the bowl";
  (void)planner.Plan(input);
  return 0;
}
