"""The parameter schema shared by the nodes, the simulator and the offline tools (no ROS)."""

from .schema import (NodeSpec, ParamDef, Schema, check_files, default_of, defaults_of,
                     file_problems, load_schema, nearest, read_sections, resolve)

__all__ = ['NodeSpec', 'ParamDef', 'Schema', 'check_files', 'default_of', 'defaults_of',
           'file_problems', 'load_schema', 'nearest', 'read_sections', 'resolve']
