# State of a VESC motor controller as its COMM_GET_VALUES reply reports it (fields as vesc_msgs/VescState).
Header header
float64 voltage_input        # V, supply voltage
float64 temperature_pcb      # deg C, MOSFET temperature
float64 temperature_motor    # deg C, motor temperature (0 without a sensor)
float64 current_motor        # A, average motor current
float64 current_input        # A, average input (battery) current
float64 speed                # ERPM, electrical revolutions per minute (sign = direction)
float64 duty_cycle           # unitless, -1..1
float64 charge_drawn         # Ah
float64 charge_regen         # Ah
int32 displacement           # tachometer (motor steps, signed)
int32 distance_traveled      # absolute tachometer (motor steps)
int32 fault_code             # VESC mc_fault_code (0 = none)
