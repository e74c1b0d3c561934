"""ament_python package seditor_ros: the safety shield, its trainer and the MuJoCo world."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "seditor_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=["seditor_ros", "seditor_ros.*", "sim_bridge", "sim_bridge.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", ["config/backstop.yaml"]),
        (f"share/{PACKAGE}/config/params", glob("config/params/*.yaml")),
        (f"share/{PACKAGE}/config/robots", glob("config/robots/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
        (f"share/{PACKAGE}/models", glob("models/*.safetensors") + glob("models/*.md")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="seditor_ros maintainers",
    maintainer_email="maintainers@seditor-ros.invalid",
    description="SEditor safety shield for ROS 2 velocity commands",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "sim_bridge = sim_bridge.bridge_node:main",
            "utility_maker = seditor_ros.nodes.utility_maker:main",
            "safety_editor = seditor_ros.nodes.safety_editor:main",
            "goal_planner = seditor_ros.nodes.goal_planner:main",
            "rule_shield = seditor_ros.nodes.rule_shield:main",
            "managed_safety_editor = seditor_ros.nodes.safety_editor:main_managed",
            "managed_rule_shield = seditor_ros.nodes.rule_shield:main_managed",
            "seditor-train = seditor_ros.cli.train:train_main",
            "seditor-eval = seditor_ros.cli.evaluate:eval_main",
            "seditor-plot = seditor_ros.cli.plot:plot_main",
            "seditor-screen = seditor_ros.cli.screen:screen_main",
            "seditor-rule-sweep = seditor_ros.cli.rule_sweep:rule_sweep_main",
            "seditor-backstop-sweep = seditor_ros.cli.backstop_sweep:backstop_sweep_main",
            "seditor-ship = seditor_ros.cli.ship:ship_main",
            "seditor-sweep = seditor_ros.cli.sweep:sweep_main",
            "seditor-report = seditor_ros.cli.report:report_main",
        ],
    },
)
