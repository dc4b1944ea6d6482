set terminal pngcairo size 1400,560 font 'Sans,11'
set output 'docs/results/curves/turn1.5.png'
set termoption noenhanced
set multiplot layout 1,2
set key top right
set grid
set xlabel 'update (shaded: the endpoint window)'
set ylabel 'detection_probability'
set title 'deterministic policy: mean over seeds'
set object 1 rect from 25000,graph 0 to 50000,graph 1 behind fc rgb '#eeeeee' fs solid noborder
plot 'docs/results/curves/turn1.5.png.dat' index 0 using 1:2 with linespoints lw 2 pt 7 ps 0.6 title 'desac', 'docs/results/curves/turn1.5.png.dat' index 1 using 1:2 with linespoints lw 2 pt 7 ps 0.6 title 'sac', 'docs/results/curves/turn1.5.png.dat' index 2 using 1:2 with linespoints lw 2 pt 7 ps 0.6 title 'sac1'
set title 'stochastic policy: mean over seeds'
set object 1 rect from 25000,graph 0 to 50000,graph 1 behind fc rgb '#eeeeee' fs solid noborder
plot 'docs/results/curves/turn1.5.png.dat' index 3 using 1:2 with linespoints lw 2 pt 7 ps 0.6 title 'desac', 'docs/results/curves/turn1.5.png.dat' index 4 using 1:2 with linespoints lw 2 pt 7 ps 0.6 title 'sac', 'docs/results/curves/turn1.5.png.dat' index 5 using 1:2 with linespoints lw 2 pt 7 ps 0.6 title 'sac1'
unset multiplot
