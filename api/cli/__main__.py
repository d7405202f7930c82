from microbake.api.cli import main

main()
