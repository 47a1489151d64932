description: a unit name with a space is unsafe in units and scripts
outcome: error
error: "services.navigation: 'rosorin nav' is not safe as a file or unit name"
patch: {services: {navigation: rosorin nav}}
