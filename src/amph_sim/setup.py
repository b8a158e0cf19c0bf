"""Build script of amph_sim (ament_python)."""

from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'amph_sim'


def tree(folder):
    """Return data_files entries installing every file under `folder` into share/."""
    entries = []
    for root, _dirs, files in os.walk(folder):
        if files:
            entries.append((os.path.join('share', package_name, root),
                            [os.path.join(root, f) for f in files]))
    return entries


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    include_package_data=True,
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*')),
    ] + tree('data') + tree('launch'),
    install_requires=['setuptools'],
    extras_require={'test': ['pytest']},
    zip_safe=True,
    maintainer='AMPH developers',
    maintainer_email='amph@example.com',
    description=('PyBullet simulation of the tendon-driven hand with a palm camera and '
                 'YCB objects: simulator node, grasp trials and dataset rendering.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'simulator = amph_sim.simulator_node:main',
            'grasp_trial = amph_sim.grasp_trial_cli:main',
            'render_dataset = amph_sim.render_dataset_cli:main',
            'demo = amph_sim.demo_session:main',
        ],
    },
)
