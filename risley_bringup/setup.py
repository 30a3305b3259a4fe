from glob import glob

from setuptools import setup

package_name = 'risley_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=[package_name],
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.xml')
         + glob('config/*.json')),
    ],
    install_requires=['setuptools'],
    extras_require={'test': ['pytest']},
    zip_safe=True,
    maintainer='Risley maintainers',
    maintainer_email='maintainers@users.noreply.risley.example',
    description="The risley graphs: launch files and the parameter files of the paper's system.",
    license='Apache-2.0',
)
