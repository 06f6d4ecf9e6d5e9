"""Scenarios: a YAML file read safely (:mod:`.yamlsafe`), validated into typed, frozen sections
(:mod:`.schema`), resolved with a variant and ``--set`` overrides (:mod:`.load`), and wired to the
plant, controller and trajectory it describes (:mod:`.adapters`).

The names below are the package's public face; ``docs/scenarios.md`` documents every key.
"""

from sil.scenario.load import (apply_set, deep_merge, light_key, load_scenario, parse_set, resolve, resolve_like,
                               validate_all, variant_names)
from sil.scenario.schema import DISTRIBUTIONS, TRACKING_LAWS, Scenario, ScenarioSpec
from sil.scenario.yamlsafe import ScenarioError, load_raw

__all__ = ["ScenarioError", "ScenarioSpec", "Scenario", "load_scenario", "load_raw", "resolve", "resolve_like", "light_key", "parse_set",
           "apply_set", "deep_merge", "variant_names", "validate_all", "TRACKING_LAWS", "DISTRIBUTIONS"]
