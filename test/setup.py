from setuptools import setup

package_name = 'risley_tests'

# Installs nothing but its package marker: the tests run from this folder (`colcon test`
# runs pytest here; the README's command runs it from the workspace root).
setup(
    name=package_name,
    version='0.1.0',
    packages=[],
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    extras_require={'test': ['pytest']},
    zip_safe=True,
    maintainer='Risley maintainers',
    maintainer_email='maintainers@users.noreply.risley.example',
    description='The risley test suite across packages.',
    license='Apache-2.0',
)
