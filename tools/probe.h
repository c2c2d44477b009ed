#pragma once
/// `behact probe URL`: a health probe for containers and scripts. `grpc://HOST:PORT[/SERVICE]`
/// calls grpc.health.v1.Health/Check; `http://HOST:PORT/PATH` expects a 2xx answer.
/// Exit 0 when healthy, 1 when not, 2 for a usage error.

namespace behact::tools {

int ProbeMain(int argc, char** argv);

}  // namespace behact::tools
