"""egotrav: semantic traversability learnt from egocentric walking video with automatic labels."""

__version__ = "0.1.0"

import os as _os

#: ONNX Runtime and OpenVINO keep usage telemetry (device and client ids, event queues) under the home and
#: temporary folders; their own documented opt-outs, read when each starts, keep every write of a verb in its
#: output folder (and egotrav's cache). A user who sets either variable decides for themselves.
for _name in ("ORT_DISABLE_TELEMETRY", "OPENVINO_TELEMETRY_OPTOUT"):
    _os.environ.setdefault(_name, "1")
