"""The optimal control problem: the collocation NLP, initial guesses and the multistart search (IPOPT)."""
