"""The benchmarks, in three kinds.

- The tables a user runs, at the top: `python -m benchmarks.<name>` for kinematic_vs_dynamic,
  n_links, dmc_bridge, evaluations, env_speed, vector_speed, train_speed and render_speed.
- `benchmarks.sweep`: the machinery the training tables share (cells, back-ends, options, table).
- `benchmarks.probes`: one-off research questions (probes/README.md); no table imports them.

The reference controllers the tables and probes compare against live in `arm_mj.reference`.
"""
