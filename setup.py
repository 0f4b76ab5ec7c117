from setuptools import find_packages, setup

setup(
    name="poppy-coach",
    version="0.1.0",
    description="A Poppy humanoid robot coach for low-back-pain rehabilitation exercises",
    long_description=open("README.md", encoding="utf-8").read(),
    long_description_content_type="text/markdown",
    license="BSD-2-Clause",
    python_requires=">=3.10",
    packages=find_packages(include=["poppy_coach", "poppy_coach.*"]),
    package_data={"poppy_coach": ["data/*.toml", "data/*/*.toml", "data/demo/*.txt.gz"]},
    install_requires=[
        "numpy>=1.24",
        "scipy>=1.14",
        "scikit-learn>=1.3",
        "threadpoolctl>=3.5",
        "tomli-w>=1.0",
    ],
    extras_require={
        "robot": ["pypot==5.0.2", "poppy-torso==3.0.0"],
        "link": ["eclipse-zenoh>=1.10,<1.11", "cryptography>=41"],
        "button": ["gpiozero>=2.0"],
        "report": ["matplotlib>=3.7"],
        "kinect2": ["pykinect2"],
        "azure": ["pykinect-azure"],
        "mediapipe": ["mediapipe"],
        "dev": ["pytest>=7", "pytest-xdist>=3.5", "hypothesis>=6", "ruff>=0.6"],
    },
    entry_points={"console_scripts": ["poppy-coach=poppy_coach.cli:main"]},
)
