"""semloc: one setup.py for catkin (catkin_python_setup) and for pip.

catkin calls this through ``catkin_python_setup()`` and takes name and version
from package.xml via catkin_pkg; pip (``pip install -e .``) uses the same
file, with catkin_pkg when present (Debian's python3-catkin-pkg) and a plain
fallback otherwise.
"""
from setuptools import setup, find_packages

PACKAGES = find_packages("src")
try:  # catkin-compatible path
    from catkin_pkg.python_setup import generate_distutils_setup

    args = generate_distutils_setup(packages=PACKAGES, package_dir={"": "src"})
except ImportError:  # pragma: no cover - plain pip on a machine without catkin_pkg
    args = dict(name="semloc", version="0.1.0", packages=PACKAGES, package_dir={"": "src"})

args.update(
    python_requires=">=3.9",
    install_requires=[
        "numpy>=1.22",
        "scipy>=1.8",
        "pyyaml>=5.4",
        "opencv-python-headless>=4.6",
        "scikit-learn>=1.2",
        "mcap>=1.1",
        "mcap-ros1-support>=0.7",
        "eclipse-zenoh>=1.0",
        "openni>=2.3",
        "matplotlib>=3.5",
        "numba>=0.60",
        "tqdm>=4.60",
    ],
    extras_require={"test": ["pytest>=7", "hypothesis>=6", "onnx>=1.12"]},
    include_package_data=True,
    package_data={"semloc": ["data/*", "data/models/*", "data/worlds/*", "data/robot/*", "data/detectors/*"]},
    entry_points={"console_scripts": ["semloc = semloc.cli:main"]},
)
setup(**args)
