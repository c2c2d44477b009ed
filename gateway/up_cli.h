#pragma once
/// `behact up`: the whole stack on loopback in one command. Starts behact-sim,
/// behact-bridge, behact-actor, behact-brain and behact-gateway (from the directory of
/// the running binary) as child processes, each on `--listen 127.0.0.1:0` (the gateway on
/// `--http-port`), reads the `LISTENING 127.0.0.1:<port>` line each prints, waits until
/// each is healthy (grpc.health.v1 Check; the gateway's /healthz), and prints
/// `ready http://127.0.0.1:<port>`. A child that dies is restarted on its old port
/// (unless --no-restart). SIGINT/SIGTERM drain and stop all of them (gateway first), exit 0.
/// A missing binary is named and the exit code is 1; bad flags exit 2.

namespace behact::gateway {

int UpMain(int argc, char** argv);

}  // namespace behact::gateway
