"""Typed stage results: what a stage's entry point returns, read by attribute, and turned into (or read back
from) the JSON users' scripts read with one method each, so the keys of that JSON stay exactly as they were."""

from __future__ import annotations

from pathlib import Path

from pydantic import BaseModel, ConfigDict, ValidationError

from egotrav.errors import InputError
from egotrav.files import finite, read_json, write_json


class StageReport(BaseModel):
    """A stage's result. `to_json` gives the keys that were set, in the order the stage set them (a key that is
    absent for some inputs stays absent); `from_json` reads that back."""

    model_config = ConfigDict(frozen=True, extra="forbid", protected_namespaces=())

    def to_json(self) -> dict:
        return finite(self.model_dump(mode="json", exclude_unset=True))

    @classmethod
    def from_json(cls, values: dict, what: str = "stage result"):
        try:
            return cls.model_validate(values)
        except ValidationError:
            raise InputError(f"this {what} is not one egotrav can read (damaged, or from another version)") from None

    def write(self, path: str | Path) -> Path:
        return write_json(path, self.to_json())

    @classmethod
    def read(cls, path: str | Path, what: str = "stage result"):
        return cls.from_json(read_json(path, what), f"{what} {path}")
