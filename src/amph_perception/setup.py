"""Build script of amph_perception (ament_python)."""

from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'amph_perception'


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
    description=('Palm camera, neural grasp classifier, labelled examples and dataset, '
                 'trainer and retraining service, EMG sources, features and gesture '
                 'classifier.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'camera_node = amph_perception.camera_node:main',
            'classifier_node = amph_perception.classifier_node:main',
            'classify = amph_perception.classify_cli:main',
            'example_collector = amph_perception.example_collector_node:main',
            'dataset_recorder = amph_perception.dataset_recorder_node:main',
            'trainer_node = amph_perception.trainer_node:main',
            'train = amph_perception.train_cli:main',
            'emg_source = amph_perception.emg_source_node:main',
            'gesture_node = amph_perception.gesture_node:main',
            'emg_eval = amph_perception.emg_eval_cli:main',
        ],
    },
)
