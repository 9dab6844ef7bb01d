# State of a VESC motor controller as its COMM_GET_VALUES reply reports it, decoded by the layout of the
# firmware version (the first twelve fields as vesc_msgs/VescState). A field the firmware's layout does not
# carry is NaN (float64) or -1 (int32); temperature_mos is then empty.
Header header
float64 voltage_input        # V, supply voltage
float64 temperature_pcb      # deg C, power stage: the PCB sensor before firmware 3.33, the filtered MOSFET temperature from 3.33
float64 temperature_motor    # deg C, motor temperature (firmware 3.33+; the firmware's reading without a sensor)
float64 current_motor        # A, average motor current
float64 current_input        # A, average input (battery) current
float64 speed                # ERPM, electrical revolutions per minute (sign = direction)
float64 duty_cycle           # unitless, -1..1
float64 charge_drawn         # Ah
float64 charge_regen         # Ah
int32 displacement           # tachometer (motor steps, signed)
int32 distance_traveled      # absolute tachometer (motor steps)
int32 fault_code             # VESC mc_fault_code (0 = none)
float64 energy_drawn         # Wh
float64 energy_regen         # Wh
float64 current_d            # A, average d-axis current (3.33+)
float64 current_q            # A, average q-axis current (3.33+)
float64[] temperature_mos    # deg C, each MOSFET sensor: six before 3.33, three from 5.x (and later 3.x builds)
float64 pid_position         # deg, position PID's angle (5.x+, later 3.x builds)
int32 controller_id          # the VESC's CAN id (5.x+, later 3.x builds)
float64 voltage_d            # V, average d-axis voltage (5.x+, later 3.x builds)
float64 voltage_q            # V, average q-axis voltage (5.x+, later 3.x builds)
int32 status                 # 6.x: bit 0 = the firmware's command timeout fired, bit 1 = kill switch active
string firmware              # firmware version the reply was decoded by, e.g. 6.02
