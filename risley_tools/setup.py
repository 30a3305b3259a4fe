from setuptools import find_packages, setup

package_name = 'risley_tools'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    extras_require={'test': ['pytest']},
    zip_safe=True,
    maintainer='Risley maintainers',
    maintainer_email='maintainers@users.noreply.risley.example',
    description='ROS-side risley commands: launch, record, experiment, calibrate, score, '
                'view, soak.',
    license='Apache-2.0',
    entry_points={
        # One module per `risley` subcommand, as risley_core's (risley_core.apps.cli).
        'risley.commands': [
            'launch = risley_tools.launcher',
            'record = risley_tools.recorder',
            'experiment = risley_tools.experiment',
            'calibrate = risley_tools.calibrate',
            'score = risley_tools.score',
            'view = risley_tools.view',
            'soak = risley_tools.soak',
        ],
    },
)
