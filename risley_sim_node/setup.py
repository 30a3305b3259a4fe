from setuptools import find_packages, setup

package_name = 'risley_sim_node'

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
    description='risley sim node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'sim_node = risley_sim_node:main',
            'controller_standin = risley_sim_node:controller_standin',
        ],
    },
)
