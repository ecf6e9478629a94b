name: none
tasks: []
