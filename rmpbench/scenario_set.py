"""The scenarios of a run or a sweep: names from the catalogue or paths of .toml files.

A path is replaced by the file's stem, the scenario's name in case keys and tables; two
scenario files with one stem are refused (their records would share keys). Each file is
read once, by the client, and sent to the workers with the cases (no shared file system).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from rmpbench.errors import ConfigError
from rmpbench.scenario import ScenarioSource, scenario_source


@dataclass
class ScenarioSet:
    """Scenario names in order, and the file of each one given by path.

    Raises (on construction):
        ValueError: two scenarios of one name from different places.
    """

    specs: list[str]
    names: list[str] = field(init=False)
    files: dict[str, str] = field(init=False)

    def __post_init__(self) -> None:
        if isinstance(self.specs, str) or not all(isinstance(s, str) for s in self.specs):
            raise ConfigError(f"scenarios: a list of names or .toml paths, got {self.specs!r}")
        self.names, self.files = [], {}
        for spec in self.specs:
            path = Path(spec)
            name, where = (path.stem, str(path.resolve())) if path.suffix == ".toml" else (spec, "")
            if name in self.names:
                if self.files.get(name, "") != where:
                    raise ConfigError(
                        f"scenarios: two scenarios named {name!r} ("
                        f"{self.files.get(name) or 'the catalogue'} and {where or 'the catalogue'}"
                        "); their results would share keys: rename one file"
                    )
                continue
            self.names.append(name)
            if where:
                self.files[name] = where

    def sources(self) -> dict[str, ScenarioSource]:
        """Every scenario's file as read now (name → source)."""
        out = {}
        for name in self.names:
            src = scenario_source(self.files.get(name, name))
            out[name] = ScenarioSource(name=name, where=src.where, data=src.data)
        return out
