description: a map name with shell metacharacters is refused
outcome: error
error: "maps.original: 'room;rm' is not safe as a file or unit name"
patch: {maps: {original: "room;rm"}}
