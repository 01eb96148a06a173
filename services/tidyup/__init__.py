"""The tidy-up orchestrator (the tidy-up paper): grasp planning, the Fig. 3 flow over the bus."""
