from carlatune.cli import main

main()
