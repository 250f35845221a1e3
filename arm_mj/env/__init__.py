"""The simulation layer: arm models, physics, the kinematic oracle, the reach task,
the dm_env and Gymnasium environments, and their registration.

Imports nothing of arm_mj's render or run layers. Importing this package alone
imports neither MuJoCo nor dm_control, so `import arm_mj` stays cheap.
"""
