# One control step of an episode, published by a simulator (or a real-drone adapter) after it
# applied the command for the previous observation. header.stamp equals the stamp of the depth
# image and odometry of the same step, so consumers can pair them exactly.

uint8 OUTCOME_RUNNING=0
uint8 OUTCOME_COLLISION=1
uint8 OUTCOME_ARRIVED=2
uint8 OUTCOME_HEIGHT_OVERRUN=3
uint8 OUTCOME_MAX_STEPS=4

std_msgs/Header header
uint64 episode_id          # rises by one at every reset
uint32 step                # 0 for the first observation after a reset, then +1 per applied command
float32 reward             # reward of the transition that led to this observation (0 at step 0)
bool terminated            # episode ended by collision, arrival or height overrun
bool truncated             # episode ended by the step limit
uint8 outcome              # one of OUTCOME_*
float32 distance_to_goal   # Euclidean distance to the safety-zone centre, metres
