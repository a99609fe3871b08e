"""Loading model weights safely: never running a pickle, never starting from silently random weights.

The project's own folders (training runs, exported models) hold safetensors only. A third-party checkpoint
that is published only as pytorch_model.bin (the paper's Mask2Former Mapillary model has only that on its
hub page) loads through torch's weights_only unpickler, which builds tensors and runs no code, and the user
is told so in one line. After loading, transformers' own report is checked: weights the checkpoint lacks,
or holds in another shape, would start random, so they are one sentence naming how many and where.
"""

from __future__ import annotations

import contextlib
import sys
from pathlib import Path

from egotrav.errors import InputError


@contextlib.contextmanager
def quiet_transformers():
    """transformers' warnings off while inside (processors warn that torchvision is missing), restored after:
    what loading reports is checked by `load`, not left to the log."""
    from transformers import logging

    before, bars = logging.get_verbosity(), logging.is_progress_bar_enabled()
    logging.set_verbosity_error()
    logging.disable_progress_bar()
    try:
        yield
    finally:
        logging.set_verbosity(before)
        if bars:
            logging.enable_progress_bar()


def load(model_class, name: str | Path, what: str, own: bool = False, may_lack: tuple[str, ...] = (), **kwargs):
    """`model_class.from_pretrained(name)` safely (see the module docstring); `own`: a folder egotrav wrote,
    which must hold safetensors; `may_lack`: prefixes of weights the caller does not use or trains anyway.
    One sentence for a missing, damaged or incomplete checkpoint."""
    folder = Path(name)
    safetensors = True
    if folder.is_dir():
        has_safetensors = any(folder.glob("*.safetensors"))
        has_pickle = any(folder.glob("pytorch_model*.bin"))
        if not has_safetensors and not has_pickle:
            raise InputError(f"{folder} holds no model weights (model.safetensors) for the {what}")
        if not has_safetensors:
            if own:
                raise InputError(
                    f"{folder} holds only pytorch_model.bin, a pickle; egotrav's own models are "
                    "safetensors: export it again with this version"
                )
            safetensors = False
    with quiet_transformers():
        try:
            model, info = _from_pretrained(model_class, name, safetensors, kwargs)
        except OSError as error:
            if safetensors and not own and not folder.is_dir() and "safetensors" in str(error).lower():
                safetensors = False  # a hub model without them
                model, info = _from_pretrained(model_class, name, False, kwargs)
            else:
                raise InputError(
                    f"no {what} {str(name)!r}: give a Hugging Face model id (with network access) or "
                    "a local model folder"
                ) from None
    lacking = [
        key
        for key in list(info.get("missing_keys", [])) + [k for k, *_ in info.get("mismatched_keys", [])]
        if not key.startswith(may_lack)
    ]
    if lacking:
        modules = sorted({".".join(key.split(".")[:2]) for key in lacking})
        raise InputError(
            f"the {what} {name} lacks {len(lacking)} of its weights or holds them in another shape "
            f"(in {', '.join(modules[:4])}{' ...' if len(modules) > 4 else ''}): they would start "
            "random; use a complete checkpoint of this architecture"
        )
    if not safetensors:
        print(
            f"egotrav: {name} has no safetensors; its pytorch_model.bin was loaded with torch's weights_only "
            "loader (tensors only, no code ran)",
            file=sys.stderr,
        )
    return model


def _from_pretrained(model_class, name, safetensors: bool, kwargs):
    try:
        return model_class.from_pretrained(name, use_safetensors=safetensors, output_loading_info=True, **kwargs)
    except OSError:
        raise
    except Exception as error:  # safetensors, torch and transformers each raise their own types for damage
        if isinstance(error, InputError):
            raise
        raise InputError(
            f"the weights of {name} cannot be read ({type(error).__name__}: damaged or cut short?)"
        ) from None
