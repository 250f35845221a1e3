"""Run a set of training cells, resumably, on local processes or on a Ray cluster, and tabulate them.

A cell is one training run (arm, mode, seed, budget, agent overrides) in its own directory
under the sweep directory. The table scripts (`benchmarks.kinematic_vs_dynamic`,
`benchmarks.n_links`, `benchmarks.dmc_bridge`) build their cells and options from here:

- cells: `Cell`, `finished_summary`, the account of a sweep's outcomes;
- backends: `run_cells` on local processes or Ray (ray_backend);
- options: the command-line options every sweep script shares;
- table: the IQM over seeds with its interval, the markdown, CSV and curves.
"""

from benchmarks.sweep.backends import BACKENDS, run_cells
from benchmarks.sweep.cells import FAILURE_FILE, BackendError, Cell, SweepResult, finished_summary, train_cell
from benchmarks.sweep.options import (add_backend_arguments, add_sweep_arguments, check_backend_arguments,
                                      check_unique, finished_cells, report_end, run_cells_from_args)
from benchmarks.sweep.table import aggregate, iqm_interval, markdown, plot_curves, write_csv, write_table

__all__ = ["BACKENDS", "FAILURE_FILE", "BackendError", "Cell", "SweepResult", "add_backend_arguments",
           "add_sweep_arguments", "aggregate", "check_backend_arguments", "check_unique", "finished_cells", "finished_summary",
           "iqm_interval", "markdown", "plot_curves", "report_end", "run_cells", "run_cells_from_args",
           "train_cell", "write_csv", "write_table"]
