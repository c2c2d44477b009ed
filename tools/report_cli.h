#pragma once
/// `behact report`: turns the per-episode CSVs written by `behact eval --out DIR` into the
/// Table I reproduction: DIR/table1.md, DIR/table1.csv and DIR/table1.png (success per task
/// family, seen and unseen, one bar per policy), and optionally a line chart of success against
/// one quantity (training steps: the paper's Fig. 3; demonstrations per variation) from a CSV
/// whose first column is x and whose other columns are success series, e.g. `step,success,episodes`
/// or `demos_per_variation,seen,unseen`.
///
/// Input: DIR/<policy>_episodes.csv with a header naming at least `policy`, `task_family`, `seen`,
/// `expressible` and `success` (0/1 or true/false). Unseen variations the behavior library cannot
/// express are reported in their own column, outside the unseen average, as the paper's Cover row.
/// Exit codes: 0 written, 1 no input or unwritable output, 2 bad flags.

namespace behact::tools {

int ReportMain(int argc, char** argv);

}  // namespace behact::tools
