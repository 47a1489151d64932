description: unit names (and the dependencies between them) come from the spec
outcome: change
patch: {services: {base: r2-base, navigation: r2-nav.service}}
