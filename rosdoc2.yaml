## rosdoc2 (docs.ros.org): the package's manual is the Sphinx project in doc/.
type: 'rosdoc2 config'
version: 1
---
settings:
  generate_package_index: true
  always_run_doxygen: false
  enable_breathe: false
  enable_exhale: false
  always_run_sphinx_apidoc: false
  override_build_type: 'ament_python'
builders:
  - sphinx: {
      name: 'antislip_ros',
      sphinx_sourcedir: 'doc/',
      output_dir: ''
    }
