"""egotrav: semantic traversability learnt from egocentric walking video with automatic labels."""

__version__ = "0.1.0"

import os as _os

from egotrav.files import user_cache as _user_cache

#: ONNX Runtime and OpenVINO keep usage telemetry (device and client ids, event queues) under the home and
#: temporary folders; their own documented opt-outs, read when each starts, keep every write of a verb in its
#: output folder (and egotrav's cache). A user who sets either variable decides for themselves.
for _name in ("ORT_DISABLE_TELEMETRY", "OPENVINO_TELEMETRY_OPTOUT"):
    _os.environ.setdefault(_name, "1")
#: Importing transformers' models imports torch's compiler, which makes its cache folder in the system's
#: temporary folder (egotrav compiles nothing): its own setting puts that folder in egotrav's cache.
try:
    _os.environ.setdefault("TORCHINDUCTOR_CACHE_DIR", str(_user_cache() / "torchinductor"))
except RuntimeError:  # no home folder to find: torch keeps its default
    pass
