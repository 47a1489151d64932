# The seed's robot (ROSOrin): its spec is the single source of truth for every file deployed to it.
mapkeeper_spec: "{{ playbook_dir }}/../specs/rosorin.yaml"
