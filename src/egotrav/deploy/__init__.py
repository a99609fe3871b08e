"""Running the estimator on a robot: ONNX export, a runtime, the 2.5D grid map and the planner."""
