description: start_order seed passes the kept graph and the start pose at launch, like the seed
outcome: change
patch: {slam: {start_order: seed}}
