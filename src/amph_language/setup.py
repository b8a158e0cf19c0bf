"""Build script of amph_language (ament_python)."""

from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'amph_language'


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
    description=('Grammar and lexicon, CYK parser, Distributed Correspondence Graph '
                 'grounding, NLU node, pocketsphinx speech node and tools.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'enroll = amph_language.enroll_cli:main',
            'nlu = amph_language.nlu_cli:main',
            'nlu_node = amph_language.nlu_node:main',
            'speech_node = amph_language.speech_node:main',
            'transcribe = amph_language.transcribe_cli:main',
            'train_dcg = amph_language.train_dcg_cli:main',
        ],
    },
)
