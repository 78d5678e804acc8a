"""Files and resources: strict atomic file sets (``files``), the shipped robot models
(``resources``), a user's URDF or SDFormat robot (``robot_files``), the provenance a
report carries (``provenance``: versions, machine load) and the per-user cache of fitted
models (``cache``).
"""

from drake_manifold.io.cache import CACHE_ENV, CacheWarning, cache_folder
from drake_manifold.io.files import (
    FILE_SET_KIND,
    FILE_SET_VERSION,
    REPORT_FORMAT_VERSION,
    dumps_strict,
    load_npz,
    read_json_object,
    report_header,
    require_arrays,
    save_npz,
    sha256_of,
    strict_json,
    verify_file_set,
    write_atomic_bytes,
    write_file_set,
    write_json,
)
from drake_manifold.io.provenance import (
    MachineLoad,
    format_machine_load,
    machine_load,
    software_versions,
)
from drake_manifold.io.resources import (
    PACKAGE_NAME,
    ConfigureParser,
    model_url,
    models_dir,
)
from drake_manifold.io.robot_files import (
    RobotFile,
    RobotFileWarning,
    add_robot_file,
    default_mesh_cache,
    read_stl,
)

__all__ = [
    "CACHE_ENV",
    "CacheWarning",
    "ConfigureParser",
    "FILE_SET_KIND",
    "FILE_SET_VERSION",
    "MachineLoad",
    "PACKAGE_NAME",
    "REPORT_FORMAT_VERSION",
    "RobotFile",
    "RobotFileWarning",
    "add_robot_file",
    "cache_folder",
    "default_mesh_cache",
    "dumps_strict",
    "format_machine_load",
    "load_npz",
    "machine_load",
    "model_url",
    "models_dir",
    "read_json_object",
    "read_stl",
    "report_header",
    "require_arrays",
    "save_npz",
    "sha256_of",
    "software_versions",
    "strict_json",
    "verify_file_set",
    "write_atomic_bytes",
    "write_file_set",
    "write_json",
]
