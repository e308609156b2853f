"""Configuration stage: parameters, scenes, TOML files. Imports only harmonicvesicle.errors and codegen.keys (stdlib only)."""

from harmonicvesicle.config.parameters import (DimensionlessGroups, FIELDS, INPUT_NAMES, Medium, PlanarFlow, Vesicle,
                                               dimensionless_groups, flow_from_groups, resolve)
from harmonicvesicle.config.scene import (MEDIUM_KEYS, MODEL_KEYS, RUN_KEYS, SAMPLES_PER_FLOW_TIME, Scene,
                                          VESICLE_KEYS, default_scene, load_scene, scene_from_dict, with_output)
from harmonicvesicle.config.tomlfile import (read_toml, tomllib)

__all__ = ['DimensionlessGroups', 'FIELDS', 'INPUT_NAMES', 'MEDIUM_KEYS', 'MODEL_KEYS', 'Medium', 'PlanarFlow',
           'RUN_KEYS', 'SAMPLES_PER_FLOW_TIME', 'Scene', 'VESICLE_KEYS', 'Vesicle', 'default_scene',
           'dimensionless_groups', 'flow_from_groups', 'load_scene', 'read_toml', 'resolve', 'scene_from_dict',
           'tomllib', 'with_output']
