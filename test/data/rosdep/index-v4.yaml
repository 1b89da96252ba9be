%YAML 1.1
# A rosdistro index (REP 153) with Kilted alone and no distribution cache. See README.md here.
---
distributions:
  kilted:
    distribution:
    - kilted/distribution.yaml
    distribution_status: active
    distribution_type: ros2
    python_version: 3
type: index
version: 4
