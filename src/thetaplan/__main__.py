from thetaplan.cli import main

main()
