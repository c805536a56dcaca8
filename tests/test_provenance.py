"""Run-environment records (scout_env.provenance) and the report's line about them."""
import numpy as np

from eval.report import environment_label, environments_md
from scout_env.provenance import cpu_description, environment_key, runtime_environment

CPUINFO = """processor\t: 0
vendor_id\t: AuthenticAMD
cpu family\t: 25
model\t\t: 1
model name\t: AMD EPYC
flags\t\t: fpu sse4_2 avx avx2 sha_ni

processor\t: 1
model name\t: something else
"""


def test_cpu_description_reads_the_first_processor_and_its_widest_vector_unit():
    d = cpu_description(CPUINFO)
    assert d == {"model": "AMD EPYC", "family": "25", "model_id": "1", "vector": "avx2"}
    assert cpu_description(CPUINFO.replace("avx2", "avx2 avx512f"))["vector"] == "avx512f"
    assert cpu_description("")["vector"] is None  # no /proc/cpuinfo (not Linux): still a record


def test_runtime_environment_names_the_installed_versions():
    env = runtime_environment()
    assert env["packages"]["numpy"] == np.__version__
    assert "mujoco" in env["packages"] and env["python"].count(".") == 2
    assert environment_key(env) == environment_key(dict(env)) and "numpy " + np.__version__ in environment_key(env)
    other = {**env, "cpu": {**env["cpu"], "vector": "avx512f" if env["cpu"]["vector"] != "avx512f" else "avx2"}}
    assert environment_key(other) != environment_key(env)


def test_report_says_when_episodes_come_from_several_environments():
    env = runtime_environment()
    rows = [{"environment": env}, {"environment": env}]
    assert environments_md(rows) == [f"- run environment (CPU; packages) of all 2 episode(s): {environment_key(env)}"]
    rows.append({})  # a summary written before session 28
    md = environments_md(rows)
    assert md[0].startswith("- 2 run environments pooled") and "  - 1 episode(s): unrecorded" in md
    assert environment_label({"environment": "from a csv"}) == "from a csv"
