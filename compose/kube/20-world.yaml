---
apiVersion: "batch/v1"
kind: "Job"
metadata:
  name: "zswarm-world"
  labels:
    "app.kubernetes.io/part-of": "zswarm"
    "zswarm/run": "kube100"
    "app.kubernetes.io/component": "world"
spec:
  backoffLimit: 2
  template:
    metadata:
      labels:
        "app.kubernetes.io/part-of": "zswarm"
        "zswarm/run": "kube100"
        "app.kubernetes.io/component": "world"
    spec:
      restartPolicy: "OnFailure"
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
      containers:
        - name: "world"
          image: "zswarm-world:latest"
          imagePullPolicy: "IfNotPresent"
          args:
            - "--scenario"
            - "/etc/zswarm/scenario.json"
            - "--out"
            - "/runs/kube100"
          env:
            - name: "ZSWARM_RUN"
              value: "kube100"
            - name: "ZSWARM_CONNECT"
              value: "tcp/zswarm-router:7447"
            - name: "ZSWARM_HEARTBEAT"
              value: "/tmp/zswarm.heartbeat"
          readinessProbe:
            exec:
              command:
                - "sh"
                - "-c"
                - "test \"$(( $(date +%s) - $(stat -c %Y /tmp/zswarm.heartbeat 2>/dev/null || echo 0) ))\" -lt 15"
            initialDelaySeconds: 10
            periodSeconds: 10
            timeoutSeconds: 2
            failureThreshold: 3
          livenessProbe:
            exec:
              command:
                - "sh"
                - "-c"
                - "test \"$(( $(date +%s) - $(stat -c %Y /tmp/zswarm.heartbeat 2>/dev/null || echo 0) ))\" -lt 15"
            initialDelaySeconds: 120
            periodSeconds: 10
            timeoutSeconds: 2
            failureThreshold: 3
          volumeMounts:
            - name: "scenario"
              mountPath: "/etc/zswarm"
              readOnly: true
            - name: "runs"
              mountPath: "/runs"
          resources:
            requests:
              cpu: "500m"
              memory: "512Mi"
            limits:
              memory: "1Gi"
      volumes:
        - name: "scenario"
          configMap:
            name: "zswarm-scenario"
        - name: "runs"
          persistentVolumeClaim:
            claimName: "zswarm-runs"
