<?xml version="1.0" encoding="UTF-8"?>
<!-- comments are fine -->
<BehaviorTree>
  <Selector>
    <Sequence><Condition> battery_low </Condition><StateAction>go_dock</StateAction></Sequence>
    <Sequence><StateAction>wander</StateAction></Sequence>
  </Selector>
</BehaviorTree>
