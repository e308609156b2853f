"""Configuration stage: parameters and dimensionless groups, scenes, their option schema, TOML files.

Owns what a user asks for and its validation (every error names the field, the value and the allowed
range); nothing here computes a simulation. Imports only harmonicvesicle.errors and codegen.keys (stdlib
only)."""

from harmonicvesicle.config.parameters import (DimensionlessGroups, FIELDS, INPUT_NAMES, Medium, PlanarFlow, Vesicle,
                                               dimensionless_groups, flow_from_groups, resolve)
from harmonicvesicle.config.scene import (MEDIUM_KEYS, MODEL_KEYS, OPTION_TABLES, RUN_KEYS, SAMPLES_PER_FLOW_TIME,
                                          ModelOptions, OutputOptions, RunOptions, Scene, SceneQuantities,
                                          VESICLE_KEYS,
                                          default_scene, load_scene, option_table, scene_from_dict, with_output)
from harmonicvesicle.config.schema import Option, check_number, options_of, read_options
from harmonicvesicle.config.tomlfile import (read_toml, tomllib)

__all__ = ['DimensionlessGroups', 'FIELDS', 'INPUT_NAMES', 'MEDIUM_KEYS', 'MODEL_KEYS', 'Medium', 'ModelOptions',
           'OPTION_TABLES', 'Option', 'OutputOptions', 'PlanarFlow', 'RUN_KEYS', 'RunOptions',
           'SAMPLES_PER_FLOW_TIME', 'Scene', 'SceneQuantities', 'VESICLE_KEYS', 'Vesicle', 'check_number', 'default_scene',
           'dimensionless_groups', 'flow_from_groups', 'load_scene', 'option_table', 'options_of', 'read_options', 'read_toml',
           'resolve', 'scene_from_dict', 'tomllib', 'with_output']
