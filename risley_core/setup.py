from setuptools import find_packages, setup

package_name = 'risley_core'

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
    description='ROS-free optics, solvers and tools of the risley Risley-prism tracker.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': ['risley = risley_core.apps.cli:main'],
        # One module per `risley` subcommand (risley_core.apps.cli says what each provides).
        'risley.commands': [
            'trace = risley_core.apps.trace',
            'locate = risley_core.apps.locate',
            'solve = risley_core.apps.solve',
            'demo = risley_core.apps.demo',
            'budget = risley_core.apps.budget',
            'bench = risley_core.apps.bench',
            'analyze = risley_core.apps.analysis',
            'ranging = risley_core.apps.ranging_study',
            'loop = risley_core.apps.loop_study',
        ],
    },
)
