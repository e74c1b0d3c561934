"""--set FIELD=VALUE is typed from the dataclass's annotations, with the field named in
every error; the ROS side imports nothing from training."""

import subprocess
import sys

import pytest

from seditor_ros.cli.overrides import parse_overrides
from seditor_ros.rule_shield import RuleShieldParameters


def test_values_take_their_fields_types() -> None:
    values = parse_overrides(["batch_size=1e3", "bfloat16=false", "learning_rate=3e-4",
                              "editor_inputs=cost_groups", "foreign_bootstrap=YES"])
    assert values == {"batch_size": 1000, "bfloat16": False, "learning_rate": 3e-4,
                      "editor_inputs": "cost_groups", "foreign_bootstrap": True}
    assert type(values["batch_size"]) is int
    assert parse_overrides(["min_points=3"], RuleShieldParameters) == {"min_points": 3}


@pytest.mark.parametrize(("pair", "message"), [
    ("batch_size=32.5", "batch_size='32.5': batch_size is a int: expected an integer"),
    ("bfloat16=maybe", "bfloat16 is a bool: expected one of"),
    ("learning_rate=fast", "learning_rate is a float"),
    ("no_such_field=1", "unknown field 'no_such_field'"),
    ("batch_size", "expected FIELD=VALUE"),
])
def test_a_bad_pair_is_refused_naming_the_field(pair: str, message: str) -> None:
    with pytest.raises(SystemExit, match=message.replace("(", r"\(").replace("[", r"\[")):
        parse_overrides([pair])


def test_the_ros_side_imports_nothing_from_training() -> None:
    modules = ["seditor_ros.demo", "seditor_ros.recording", "sim_bridge.bridge_node",
               *(f"seditor_ros.nodes.{name}" for name in (
                   "safety_editor", "rule_shield", "utility_maker", "goal_planner"))]
    code = ("import sys\n" + "".join(f"import {module}\n" for module in modules)
            + "print(sorted(m for m in sys.modules if m.startswith('seditor_ros.training')))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=120, check=True)
    assert result.stdout.strip() == "[]"
