#pragma once
/// `behact expert-eval` and `behact record-demos`: the scripted expert through the full path.
/// This process runs the simulated cell (sim::SimCore) behind its DDS driver, starts
/// behact-bridge as a child process on the same DDS domain, and drives it over gRPC
/// (RobotBridge.Execute with the expert's discrete action, RobotBridge.Observe for the camera
/// frames), exactly as the gateway drives a real arm.
///
/// Demonstrations are written in the behact-demos/1 format (services/demos/demo_format.h).

namespace behact::tools {

/// `behact expert-eval [flags]`: success per variation and `expert_success_rate=<fraction>` on
/// stdout. Exit 0, 1 on an error, 2 on bad flags.
int ExpertEvalMain(int argc, char** argv);

/// `behact record-demos --out DIR [flags]`. Exit 0, 1 on an error, 2 on bad flags.
int RecordDemosMain(int argc, char** argv);

}  // namespace behact::tools
