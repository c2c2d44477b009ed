#pragma once
/// `behact reload-actor --actor HOST:PORT --model PATH`: asks a running behact-actor to load PATH
/// (a checkpoint, a run directory or PATH,PATH,...; resolved on the actor's machine) and swap it
/// in (Actor.ReloadModel). Prints the served model's info. Exit 0 on success, 1 when the actor
/// refuses (the reason printed; it keeps the model it served) or cannot be reached, 2 for a usage
/// error.

namespace behact::tools {

int ReloadActorMain(int argc, char** argv);

}  // namespace behact::tools
