# lit configuration for etac's FileCheck tests. The build writes
# lit.site.cfg.py (paths of the tools) and points lit at this file.
import os
import lit.formats

config.name = "etac"
config.test_format = lit.formats.ShTest(execute_external=False)
config.suffixes = [".test", ".etair"]
config.excludes = ["Inputs", "lit.cfg.py", "lit.site.cfg.py"]
config.test_source_root = os.path.dirname(__file__)
config.test_exec_root = os.path.join(config.etac_obj_root, "tests", "lit")

config.environment["PATH"] = os.pathsep.join(
    [config.etac_bin_dir, config.llvm_tools_dir, config.environment.get("PATH", "")])
# %expect_error [--no-output PATH]... -- CMD: CMD must exit 1 with one line on
# stderr (printed for FileCheck) and leave no PATH behind; see Inputs/expect_error.py.
config.substitutions.append(("%expect_error", config.python + " " + os.path.join(os.path.dirname(__file__), "Inputs", "expect_error.py")))
config.substitutions.append(("%python", config.python))
config.substitutions.append(("%etac", os.path.join(config.etac_bin_dir, "etac")))
