from setuptools import find_packages, setup

setup(
    name="legged_fault",
    version="0.1.0",
    description="Fault-tolerant quadruped locomotion (DreamFLEX) on MuJoCo and rsl-rl",
    # the Go1 model and the experiment files live at the repository's top level and ship inside the
    # package, found through importlib.resources (RESOURCES and EXPERIMENTS in legged_fault/__init__.py)
    packages=find_packages(include=["legged_fault", "legged_fault.*"])
    + ["legged_fault.resources", "legged_fault.experiments"],
    package_dir={"legged_fault.resources": "resources", "legged_fault.experiments": "experiments"},
    package_data={"legged_fault.resources": ["robots/go1/*.xml"], "legged_fault.experiments": ["*.yaml"]},
    python_requires=">=3.10",
    install_requires=[
        "torch>=2.3",
        "rsl-rl-lib==5.5.1",  # pinned: its PPO/runner API moves between releases
        "mujoco>=4.0,<5",
        "gymnasium>=1.0",
        "trimesh>=4.0",
        "rerun-sdk>=0.41",
        "tensorboard>=2.14",
        "numpy>=1.26",
        "pyyaml>=6.0",
        "matplotlib>=3.8",  # the evaluation figures
        "onnx>=1.16",  # export: the ONNX file, checked with onnx's reference evaluator
        "onnxscript>=0.2",  # torch's dynamo ONNX exporter needs it
    ],
    extras_require={"test": ["pytest>=8.0", "onnxruntime>=1.17"]},  # onnxruntime runs the exported file
    entry_points={"console_scripts": ["legged-fault=legged_fault.cli:main"]},
)
