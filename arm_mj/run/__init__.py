"""The run layer: configs, the one training loop, the held-out evaluation,
checkpoints, plots and loading a policy back. Imports the env and render layers."""
