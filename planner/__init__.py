"""The offline planner: OMPL torso-pose sampling, crawl stance sequencing and a CasADi/IPOPT refinement."""
